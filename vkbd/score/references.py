"""Built-in published references: the user means of Hetzel et al. 2021, Tables 3 and 4 (Dudley et al. 2019).

The paper gives the users' means, its model's means and the model's z-scores, but not the users'
standard deviations. Eq. (7), z = (model − mean) / std, gives std = (model − mean) / z. We compute
that here from the numbers exactly as printed (so the derivation is checkable), together with the
range the std could take given the rounding of the printed numbers. Every output marks these stds
as derived.
"""

from __future__ import annotations

from dataclasses import dataclass
from decimal import Decimal

from vkbd.errors import VkbdError

PAPER = "Hetzel et al. 2021, Tables 3 and 4 (users: Dudley et al. 2019, 24 participants)"


def _half_unit(s: str) -> float:
    """Half a unit in the last printed digit: the rounding error of a printed number."""
    exp = Decimal(s).as_tuple().exponent
    return 0.5 * 10.0 ** int(exp)


@dataclass(frozen=True)
class ReferenceMetric:
    """One metric of a published table, as printed (strings keep the printed precision)."""

    users_mean: str
    model_mean: str
    model_z: str

    @property
    def mean(self) -> float:
        return float(self.users_mean)

    @property
    def std(self) -> float:
        """Derived: std = (model − mean) / z (eq. 7 solved for std)."""
        return (float(self.model_mean) - float(self.users_mean)) / float(self.model_z)

    @property
    def std_range(self) -> tuple[float, float]:
        """Smallest and largest std consistent with the rounding of the three printed numbers."""
        d = float(self.model_mean) - float(self.users_mean)
        dd = _half_unit(self.model_mean) + _half_unit(self.users_mean)
        z = float(self.model_z)
        dz = _half_unit(self.model_z)
        cands = [(d + a) / (z + b) for a in (-dd, dd) for b in (-dz, dz)]
        return min(cands), max(cands)

    @property
    def derivation(self) -> str:
        lo, hi = self.std_range
        return (f"({self.model_mean} − {self.users_mean}) / {self.model_z} = {self.std:.4g}; "
                f"rounding of the printed numbers allows {lo:.4g} to {hi:.4g}")


@dataclass(frozen=True)
class Reference:
    name: str
    condition: str
    table: str
    description: str
    n_participants: int
    metrics: dict[str, ReferenceMetric]  # keys as in stats.METRICS


REFERENCES: dict[str, Reference] = {
    "dudley2019-mid-air": Reference(
        name="dudley2019-mid-air", condition="mid-air", table="Table 3 (D_ma2)",
        description="Dudley et al. 2019, mid-air two-finger typing, 24 participants, as reported in " + PAPER,
        n_participants=24,
        metrics={"iki_ms": ReferenceMetric("306", "342", "0.4268"),
                 "cer_pct": ReferenceMetric("9.95", "9.93", "-0.0029"),
                 "wpm": ReferenceMetric("42.1", "37.6", "-0.4013")}),
    "dudley2019-surface": Reference(
        name="dudley2019-surface", condition="surface", table="Table 4 (D_sur2)",
        description="Dudley et al. 2019, surface-aligned two-finger typing, 24 participants, as reported in " + PAPER,
        n_participants=24,
        metrics={"iki_ms": ReferenceMetric("244", "306", "0.7046"),
                 "cer_pct": ReferenceMetric("12.25", "3.88", "-0.7911"),
                 "wpm": ReferenceMetric("55.605", "40.93", "-0.729")}),
}


def get_reference(name: str) -> Reference:
    try:
        return REFERENCES[name]
    except KeyError:
        raise VkbdError(f"--reference {name!r}: unknown reference; built in: {', '.join(REFERENCES)}") from None
