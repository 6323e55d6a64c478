"""Studies of a design over many flights: seeded whole tours with every parameter off
(`montecarlo`), the per-axis robustness benchmark (`robustness`, `robustness_axes`,
`robustness_score`), fault injection (`faults`), one mechanism switched off at a time
(`ablation`), and where their flights run (`executors`)."""
