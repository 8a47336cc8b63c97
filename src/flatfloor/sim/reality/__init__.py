"""The reality the controller does not know: the true platform and its effects, drawn
from a distribution with its own seed (:mod:`.spec`, :mod:`.draw`); :mod:`.momentum` splits a
run's angular momentum by cause against its truth (a diagnostic); see docs/reality.md."""

from flatfloor.sim.reality.draw import TRUTH_DIR, MocapEffects, PlantEffects, Reality, draw_reality
from flatfloor.sim.reality.spec import REALITY_PRESETS, RealitySpec, reality_section, reality_spec

__all__ = ["TRUTH_DIR", "MocapEffects", "PlantEffects", "Reality", "draw_reality", "REALITY_PRESETS", "RealitySpec",
           "reality_section", "reality_spec"]
