"""The fail-safe of thesis §7.3.3: reset the humanoid before a fall shows in the estimates.

For a stable state the value V(s) stays near r_bar / (1 - gamma); when the humanoid starts to fall it
drops. `value` mode keeps a running mean of the values of visited states and fires when the value has
been below kappa times it for `consecutive` frames in a row (thesis: kappa = 0.6, one frame; a model card
may calibrate both on val). `naive` fires when the head is below a height (the baseline that resets only
once the fall has happened), `off` never fires.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

__all__ = ["FAIL_SAFE_MODES", "THESIS_CONSECUTIVE", "THESIS_KAPPA", "FailSafe", "calibrate"]

FAIL_SAFE_MODES = ("value", "naive", "off")
THESIS_KAPPA = 0.6  # the thesis's threshold and low frames in a row: the defaults wherever a card names none
THESIS_CONSECUTIVE = 1


@dataclass
class FailSafe:
    mode: str = "value"
    kappa: float = THESIS_KAPPA
    head_height: float = 0.9  # m, the naive rule
    warmup: int = 15  # states averaged before the value rule may fire
    consecutive: int = THESIS_CONSECUTIVE  # low frames in a row that fire the value rule
    mean: float = field(default=0.0, init=False)
    count: int = field(default=0, init=False)
    lows: int = field(default=0, init=False)

    def __post_init__(self) -> None:
        if self.mode not in FAIL_SAFE_MODES:
            raise ValueError(f"fail-safe mode {self.mode!r} is not one of {', '.join(FAIL_SAFE_MODES)}")
        if not 0.0 < self.kappa < 1.0:
            raise ValueError(f"kappa must be in (0, 1), not {self.kappa}")
        if self.consecutive < 1:
            raise ValueError(f"consecutive must be at least 1, not {self.consecutive}")

    def low(self, value: float) -> bool:
        """The value rule's verdict on a state (whatever the mode): below kappa times the running mean."""
        return self.count >= self.warmup and value < self.kappa * self.mean

    def check(self, value: float, head_height: float) -> bool:
        """True when the humanoid should be reset now; otherwise the value joins the running mean."""
        low = self.low(value)
        self.lows = self.lows + 1 if low else 0
        if self.mode == "naive":
            fire = head_height < self.head_height
        elif self.mode == "value":
            fire = self.lows >= self.consecutive
        else:
            fire = False
        if fire:
            self.lows = 0
        if not fire and not low:
            self.count += 1
            self.mean += (value - self.mean) / self.count
        return fire


def calibrate(
    episodes: Sequence[tuple[Sequence[float], bool]], within: int = 45
) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """kappa and the low frames in a row of the value rule, from val episodes given as (values per step,
    whether the episode ended in a fall): the rule runs over each episode's values; a firing within
    `within` steps before the fall detects it (once per episode), any other firing is a false alarm. The
    best of detections - false alarms wins (ties: the thesis's kappa = 0.6, then fewer frames). Returns
    the best candidate and all of them ({kappa, consecutive, detected, false_alarms}); the best also says
    whether it is `accepted`: only a rule that detects more falls than it raises false alarms is worth
    turning on (each firing resets the humanoid; one that is more often wrong than right does more harm
    than none). Every trainer applies this one rule (EgoPose's trainer used to keep the best candidate
    whatever its score)."""
    rows = []
    for consecutive in (1, 2, 3):
        for kappa in (THESIS_KAPPA, 0.5, 0.4, 0.7, 0.3):
            hits = false = 0
            for values, fell in episodes:
                fs = FailSafe("value", kappa, consecutive=consecutive)
                fired = [t for t, x in enumerate(values) if fs.check(float(x), 1.5)]
                end = len(values) if fell else None
                for t in fired:
                    if end is not None and end - t <= within:
                        hits += 1
                        break
                    false += 1
            rows.append({"kappa": kappa, "consecutive": consecutive, "detected": hits, "false_alarms": false})
    best = max(rows, key=lambda r: (r["detected"] - r["false_alarms"], r["kappa"] == THESIS_KAPPA, -r["consecutive"]))
    return best | {"accepted": best["detected"] > best["false_alarms"]}, rows
