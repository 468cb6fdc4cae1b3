"""Whether a design would pass a flight-control review: margins on the sampled loop and stability
over the tail's uncertainty set (``control.requirements``, ``uncertainty``).

Checked on the loop that runs (``simulation.rate_hz``, ``delay_samples``; ``margins``):

- common-mode gain margins, both ways, >= ``gain_margin_db``;
- the simultaneous input disk margin >= ``disk_margin_db`` and the loop-at-a-time ones >=
  ``loop_gain_margin_db`` and ``loop_phase_margin_deg``;
- both on the plant of the retained modes and on the spillover plant (``spillover_factor`` times
  the modes: a flight system's margins hold on its fullest model, where the modes a design
  leaves out are; the default rdlqg without a roll-off kept 6.3 dB on the one and 2.1 dB, at
  173 Hz, on the other, and a clearance point combining the set's errors was unstable there);
- spectral radius <= ``max_spectral_radius`` at every corner of the set (stiffness, damping,
  common-mode actuator effectiveness, airspeed: :func:`uncertainty.corners`), on the plant of
  the retained modes and on the spillover plant with ``spillover_factor`` times as many.

:class:`RequirementCheck` is the tuner's acceptance test (the margins, then the corners, stopping
at the first radius over the limit) and the summary every design report carries
(:meth:`RequirementCheck.report`).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..config.tail import TailConfig
from .margins import SampledMargins, gain_db
from .plant import Plant
from .controller import Controller
from .uncertainty import ModelError, corners, perturbed_plant


_UNBUILT = object()  # the spillover problem not asked for yet


@dataclass(frozen=True)
class RobustStability:
    """The worst spectral radius over a set of plants, and where."""

    radius: float
    where: ModelError
    n_modes: int
    n_plants: int

    def summary(self) -> dict[str, object]:
        return {
            "worst_spectral_radius": self.radius,
            "worst_point": self.where.label(),
            "n_modes": self.n_modes,
            "n_points": self.n_plants,
        }


class RequirementCheck:
    """The requirements of ``config`` for designs on ``problem``'s plant; ``spillover``: the
    spillover problem when first needed (None: not evaluated, e.g. ``spillover_factor`` 1)."""

    def __init__(
        self,
        config: TailConfig,
        problem,
        spillover: Callable[[], object | None] | None = None,
    ) -> None:
        s = config.simulation
        self.config, self.problem = config, problem
        self.req = config.control.requirements
        self.margins = SampledMargins(1.0 / s.rate_hz, s.delay_samples)
        self._spillover, self._big = spillover, _UNBUILT
        self._plants: dict[int, list[tuple[ModelError, Plant]]] = {}
        self._verdicts: dict[int, tuple[Controller, bool]] = {}

    # The plants of the set, built on first use (16 corners each).
    def _corner_plants(self, problem) -> list[tuple[ModelError, Plant]]:
        key = id(problem)
        if key not in self._plants:
            self._plants[key] = [
                (e, perturbed_plant(problem.aero, problem.buffet, e))
                for e in corners(self.config.uncertainty)
            ]
        return self._plants[key]

    def spillover_problem(self):
        """The spillover problem (built on first use), or None where it is not evaluated."""
        if self._big is _UNBUILT:
            self._big = None if self._spillover is None else self._spillover()
        return self._big

    def robust_stability(self, ctrl: Controller, problem=None, stop: float = np.inf):
        """:class:`RobustStability` of ``ctrl`` over the corners of ``problem`` (default: the
        design's), stopping at the first radius over ``stop``."""
        problem = problem or self.problem
        worst, where = -1.0, ModelError()
        plants = self._corner_plants(problem)
        for error, plant in plants:
            r = self.margins.spectral_radius(plant, ctrl)
            if r > worst:
                worst, where = r, error
            if worst > stop:
                break
        return RobustStability(worst, where, problem.plant.n_modes, len(plants))

    def _meets(self, problem, ctrl: Controller) -> bool:
        """The margins (:meth:`_margin_failures`, the one place their thresholds are) and
        then the corners, stopping at the first radius over the limit."""
        limit = self.req.max_spectral_radius
        return not self._margin_failures(problem.plant, ctrl, "", output=False)[2] and (
            self.robust_stability(ctrl, problem, stop=limit).radius <= limit
        )

    def __call__(self, ctrl: Controller) -> bool:
        """Whether ``ctrl`` meets every requirement (cheaper checks first): the margins and the
        corners on the design's plant, then on the spillover plant (the margins of a flight
        system hold on its fullest model: there the modes the design leaves out are)."""
        hit = self._verdicts.get(id(ctrl))
        if hit is not None and hit[0] is ctrl:
            return hit[1]
        ok = self._meets(self.problem, ctrl)
        if ok:
            big = self.spillover_problem()
            ok = big is None or self._meets(big, ctrl)
        if len(self._verdicts) > 64:
            self._verdicts.clear()
        self._verdicts[id(ctrl)] = (ctrl, bool(ok))
        return bool(ok)

    def _margin_failures(self, plant: Plant, ctrl: Controller, where: str, output: bool = True):
        """(gain margins, disk margins or None, what misses) on ``plant`` (``output``: the
        sensor side's disk margins too, which are reported, not required)."""
        r = self.req
        lo, hi = self.margins.gain_margins(plant, ctrl)
        if np.isnan(hi):
            return (lo, hi), None, [f"the sampled loop {where} is unstable"]
        dm = self.margins.disk_margins(plant, ctrl, output)
        failed = []
        if gain_db(hi) < r.gain_margin_db:
            failed.append(
                f"upper common-mode gain margin {gain_db(hi):.1f} dB < {r.gain_margin_db:g} dB "
                f"{where}"
            )
        if lo > 0 and -gain_db(lo) < r.gain_margin_db:
            failed.append(
                f"lower common-mode gain margin {gain_db(lo):.1f} dB > "
                f"-{r.gain_margin_db:g} dB {where}"
            )
        sim, one = dm.input_simultaneous, dm.input_loop_at_a_time
        if sim.gain_db < r.disk_margin_db:
            failed.append(
                f"simultaneous input disk margin +-{sim.gain_db:.1f} dB "
                f"(+-{sim.phase_deg:.0f} deg at {sim.freq_hz:.3g} Hz) < "
                f"+-{r.disk_margin_db:g} dB {where}"
            )
        if one.gain_db < r.loop_gain_margin_db or one.phase_deg < r.loop_phase_margin_deg:
            failed.append(
                f"loop-at-a-time input disk margin +-{one.gain_db:.1f} dB / "
                f"+-{one.phase_deg:.0f} deg at {one.freq_hz:.3g} Hz < +-"
                f"{r.loop_gain_margin_db:g} dB / +-{r.loop_phase_margin_deg:g} deg {where}"
            )
        return (lo, hi), dm, failed

    def report(self, ctrl: Controller) -> dict[str, object]:
        """Every figure and the verdict: ``gain_margin_db`` (upper), ``lower_gain_margin_db``
        (None: no lower limit) and ``disk_margins`` of the design's plant, the same of the
        spillover plant under ``spillover_margins`` (None: not evaluated), ``robust_stability``
        (the corners with the retained modes and with the spillover plant's), ``met`` and
        ``failed`` (what misses, with its figure and the requirement)."""
        r, modal = self.req, self.problem.aero.modal
        names = (modal.patch_names, modal.sensor_names)
        n = self.problem.plant.n_modes
        (lo, hi), dm, failed = self._margin_failures(
            self.problem.plant, ctrl, f"with the {n} retained modes"
        )
        rs = [self.robust_stability(ctrl)]
        big = self.spillover_problem()
        spill = None
        if big is not None:
            (blo, bhi), bdm, bfailed = self._margin_failures(
                big.plant, ctrl, f"with {big.plant.n_modes} modes"
            )
            failed += bfailed
            rs.append(self.robust_stability(ctrl, big))
            spill = {
                "n_modes": big.plant.n_modes,
                "gain_margin_db": gain_db(bhi),
                "lower_gain_margin_db": gain_db(blo) if blo > 0 else None,
                "disk_margins": bdm.summary(*names) if bdm is not None else None,
            }
        for x in rs:
            if x.radius > r.max_spectral_radius:
                failed.append(
                    f"spectral radius {x.radius:.5f} > {r.max_spectral_radius:g} with "
                    f"{x.n_modes} modes at {x.where.label()}"
                )
        return {
            "gain_margin_db": gain_db(hi),
            # None: stable down to zero actuator effectiveness (no lower limit).
            "lower_gain_margin_db": gain_db(lo) if lo > 0 else None,
            "disk_margins": dm.summary(*names) if dm is not None else None,
            "spillover_margins": spill,
            "robust_stability": [x.summary() for x in rs],
            "met": not failed,
            "failed": failed,
            "enforced": r.enforce,
            "targets": dataclasses.asdict(r),  # control.requirements, as the report shows them
        }
