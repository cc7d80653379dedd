"""The fail-safe of thesis §7.3.3: reset the humanoid before a fall shows in the estimates.

For a stable state the value V(s) stays near r_bar / (1 - gamma); when the humanoid starts to fall it
drops. `value` mode keeps a running mean of the values of visited states and fires when the current
value is below kappa times it (kappa = 0.6). `naive` fires when the head is below a height (the
baseline that resets only once the fall has happened), `off` never fires.
"""

from __future__ import annotations

from dataclasses import dataclass, field

__all__ = ["FAIL_SAFE_MODES", "FailSafe"]

FAIL_SAFE_MODES = ("value", "naive", "off")


@dataclass
class FailSafe:
    mode: str = "value"
    kappa: float = 0.6
    head_height: float = 0.9  # m, the naive rule
    warmup: int = 15  # states averaged before the value rule may fire
    mean: float = field(default=0.0, init=False)
    count: int = field(default=0, init=False)

    def __post_init__(self) -> None:
        if self.mode not in FAIL_SAFE_MODES:
            raise ValueError(f"fail-safe mode {self.mode!r} is not one of {', '.join(FAIL_SAFE_MODES)}")
        if not 0.0 < self.kappa < 1.0:
            raise ValueError(f"kappa must be in (0, 1), not {self.kappa}")

    def low(self, value: float) -> bool:
        """The value rule's verdict on a state (whatever the mode): below kappa times the running mean."""
        return self.count >= self.warmup and value < self.kappa * self.mean

    def check(self, value: float, head_height: float) -> bool:
        """True when the humanoid should be reset now; otherwise the value joins the running mean."""
        if self.mode == "naive":
            fire = head_height < self.head_height
        elif self.mode == "value":
            fire = self.low(value)
        else:
            fire = False
        if not fire and not self.low(value):
            self.count += 1
            self.mean += (value - self.mean) / self.count
        return fire
