"""`report.html` of a run folder: the page (`page`), its sections (`sections`) and its HTML
building blocks (`html`); a consumer of the run folder, built from its files alone."""
