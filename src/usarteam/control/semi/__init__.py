"""The MAXQ semi-autonomous team controller (paper sections 3 and 4.3-4.5), one file per job:

- :mod:`~usarteam.control.semi.controller`: :class:`SemiAutonomousController` (the agents,
  acting, observing, takeover / hand-back);
- :mod:`~usarteam.control.semi.config`: :class:`SemiConfig`;
- :mod:`~usarteam.control.semi.memory`: what it remembers about each robot;
- :mod:`~usarteam.control.semi.allocation`: sub-scene allocation (Root's candidates, the time
  saved by joining, eq. 12's joint exit);
- :mod:`~usarteam.control.semi.targets`: NG's targets and the desired direction ``D_E``;
- :mod:`~usarteam.control.semi.help`: the help-request queue;
- :mod:`~usarteam.control.semi.victims`: victim candidates and the camera;
- :mod:`~usarteam.control.semi.bookkeeping`: reward bookkeeping.
"""

from usarteam.control.semi.allocation import open_unknown_cells
from usarteam.control.semi.config import SemiConfig
from usarteam.control.semi.controller import SemiAutonomousController
from usarteam.control.semi.victims import BAND_HIGH, BAND_UNCERTAIN, VictimCandidateRecord

__all__ = [
    "BAND_HIGH",
    "BAND_UNCERTAIN",
    "SemiAutonomousController",
    "SemiConfig",
    "VictimCandidateRecord",
    "open_unknown_cells",
]
