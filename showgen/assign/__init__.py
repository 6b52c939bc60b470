"""Assignment: who goes where in a transition, solved exactly and certified.

``from showgen.assign import assign, Assignment`` is the stage's contract.
"""

from showgen.assign.api import OBJECTIVES, Assignment, assign
from showgen.assign.certificate import check_certificate

__all__ = ["OBJECTIVES", "Assignment", "assign", "check_certificate"]
