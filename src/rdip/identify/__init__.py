"""Parameter estimation for a user's own rig (paper section 2.3; docs/reference/identification.md).

Modules, one job each:
    reduced      the single- and double-pendulum models, both from rdip.core.model's one definition
    simulate     simulation over a record with forward sensitivities (native code when possible)
    recording    the recording CSV format, its validation, the arm input from recorded theta
    experiments  excitation command sequences at 1 kHz (free decay, sine, chirp) and their files
    synthetic    recordings made by the package's simulated rig (for tests and accuracy studies)
    estimate     output-error least squares, standard errors, correlations, identifiability
    coulomb      Coulomb friction beside the viscous one, where the record tells them apart
    report       the printed table and the parameter file's [provenance]
    figure       measured versus simulated angles
"""

from rdip.identify.coulomb import identify_with_coulomb
from rdip.identify.estimate import (
    ArmInput,
    Estimate,
    IdentificationError,
    arm_input_from_commands,
    arm_input_from_recording,
    identify,
    pendulum_invariants,
)
from rdip.identify.experiments import ArmLimits, Excitation, chirp, free_decay, sine
from rdip.identify.recording import Recording, RecordingError, read_recording, write_recording
from rdip.identify.reduced import (
    COULOMB_FREE,
    DEFAULT_FREE,
    DOUBLE,
    SINGLE,
    get_model,
    single_pendulum_coefficients,
)

__all__ = [
    "COULOMB_FREE",
    "DEFAULT_FREE",
    "DOUBLE",
    "SINGLE",
    "ArmInput",
    "ArmLimits",
    "Estimate",
    "Excitation",
    "IdentificationError",
    "Recording",
    "RecordingError",
    "arm_input_from_commands",
    "arm_input_from_recording",
    "chirp",
    "free_decay",
    "get_model",
    "identify",
    "identify_with_coulomb",
    "pendulum_invariants",
    "read_recording",
    "sine",
    "single_pendulum_coefficients",
    "write_recording",
]
