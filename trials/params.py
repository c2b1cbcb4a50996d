"""One trial's parameters: a flat, frozen record of every field a spec may set, with its default.

This is the single place where trial-level defaults live. Scene, plant, sensor and controller
objects are built from it in ``tasks.py`` and check their own physical validity there; this module
checks names and types, so a misspelt field or a string where a number belongs is refused before
anything runs.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields

SCENES = ("peg", "plate")


@dataclass(frozen=True)
class TrialParams:
    controller: str = "impedance_inner"
    scene: str = "peg"
    seed: int = 0
    # peg (section 3.2): Table 2's clearance; the desired path runs misalignment_mm off the bore
    # axis in Z (negative: below it). -14 mm is chosen so that impedance control's new reference
    # rises ~1.4 cm above the original path (section 3.2.2); the paper does not state it.
    clearance_mm: float = 0.5
    misalignment_mm: float = -14.0
    chamfer_mm: float = 15.0
    # plate (section 3.3): the plate's initial tilt relative to the wall
    tilt_deg: float = 3.0
    # the approach: start approach_mm before the entry face / wall, cruise at speed_mps with 0.5 s
    # ramps; 17.5 mm at 10 mm/s makes contact about 2 s after the start (section 3.2.2)
    approach_mm: float = 17.5
    speed_mps: float = 0.01
    press_mm: float = 15.0  # plate: X_d continues this far past the wall's face
    force_n: float = 10.0  # F_d along the push direction for the hybrid laws (plate)
    hold_s: float = 1.0
    # plant
    friction: bool = True
    env_stiffness_n_per_m: float = 0.0  # 0: rigid
    contact_mu: float = -1.0  # < 0: the scene's default
    sensor_noise_n: float = 0.3  # force noise std; the moment's is this times 1/30 m
    sensor_lowpass_hz: float = 500.0
    substeps: int = 10
    # the controller's believed model
    model_mass_scale: float = 1.0
    gain_set: str = "default"  # which of the spec's gain sets gave ``gains`` (for comparisons)
    gains: dict = field(default_factory=dict, compare=True, hash=False)
    label: str = ""  # set by the grid from the axes beyond scene/clearance/tilt/controller/seed

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name == "gains":
                if not isinstance(value, dict):
                    raise ValueError(f"spec field gains must be a table of gain names, got {value!r}")
                continue
            expected = f.type if isinstance(f.type, type) else {"str": str, "int": int, "float": float, "bool": bool}[f.type]
            if expected is float and isinstance(value, int) and not isinstance(value, bool):
                object.__setattr__(self, f.name, float(value))
                value = float(value)
            if not isinstance(value, expected) or (expected is int and isinstance(value, bool)):
                raise ValueError(f"spec field {f.name} must be a {expected.__name__}, got {value!r}")
            if expected is float and not math.isfinite(value):
                raise ValueError(f"spec field {f.name} must be finite, got {value!r}")
        from controllers import CONTROLLERS  # here, so that the command line starts without numpy

        if self.controller not in CONTROLLERS:
            raise ValueError(f"spec field controller must be one of {', '.join(CONTROLLERS)}, got {self.controller!r}")
        if self.scene not in SCENES:
            raise ValueError(f"spec field scene must be one of {', '.join(SCENES)}, got {self.scene!r}")
        for name in ("approach_mm", "speed_mps", "hold_s", "sensor_lowpass_hz", "model_mass_scale"):
            if getattr(self, name) <= 0:
                raise ValueError(f"spec field {name} must be > 0, got {getattr(self, name)!r}")
        for name in ("press_mm", "force_n", "env_stiffness_n_per_m", "sensor_noise_n"):
            if getattr(self, name) < 0:
                raise ValueError(f"spec field {name} must be >= 0, got {getattr(self, name)!r}")
        if self.seed < 0:
            raise ValueError(f"spec field seed must be >= 0, got {self.seed!r}")

    @property
    def trial_id(self) -> str:
        """Readable and deterministic, e.g. ``peg-c0.5mm-impedance_inner-s0``."""
        where = f"c{self.clearance_mm:g}mm" if self.scene == "peg" else f"t{self.tilt_deg:g}deg"
        base = f"{self.scene}-{where}-{self.controller}-s{self.seed}"
        return f"{base}-{self.label}" if self.label else base

    def as_dict(self) -> dict:
        return asdict(self)


FIELD_NAMES = tuple(f.name for f in fields(TrialParams))
