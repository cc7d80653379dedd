"""Lockstep replay: a bag played through nodes of this process on sim time, deterministically.

Its own package because it needs both storage (physpose.bag) and the runtime (physpose.node): the bag
package sits below the runtime and imports none of it.
"""

from physpose.replay.lockstep import Lockstep, LockstepResult

__all__ = ["Lockstep", "LockstepResult"]
