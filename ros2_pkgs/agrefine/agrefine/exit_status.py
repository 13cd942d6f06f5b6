"""The exit statuses of agrefine's commands and nodes: the one table.

======  ==============================================================================
status  meaning
======  ==============================================================================
0       success: every subsystem solved / every entry certified / verdict ``satisfied``
1       a result that is not a success: a subsystem failed, an uncertified entry, a
        closed-loop violation, verdict ``violated``
2       user error: a bad problem, launch or keystore file, a bad argument or parameter;
        work beyond the budget, or its time or memory budget ran out (:mod:`agrefine.budget`)
3       verdict ``refused``: the coordinator never actuated (a failed, missing,
        uncertified or unauthenticated controller, or an empty guaranteed region)
4       verdict ``aborted``: the run was ended mid-plan (the simulator restarted and
        could not resume)
5       verdict ``stalled``: no state within the liveness deadline of a plan step
6       ``agrefine testbed`` itself failed (set-up, discovery, a cut not applied, a
        Fast DDS error line, a packet outside the testbed)
128+s   stopped by signal ``s`` (130 SIGINT, 143 SIGTERM)
======  ==============================================================================
"""
from __future__ import annotations

__all__ = ["SUCCESS", "FAILURE", "USER_ERROR", "REFUSED", "ABORTED", "STALLED", "TESTBED_FAILED",
           "VERDICT_STATUS", "verdict_status"]

SUCCESS = 0
FAILURE = 1
USER_ERROR = 2
REFUSED = 3
ABORTED = 4
STALLED = 5
TESTBED_FAILED = 6

#: Exit status of each final verdict of a closed-loop run.
VERDICT_STATUS = {"satisfied": SUCCESS, "violated": FAILURE, "refused": REFUSED,
                  "aborted": ABORTED, "stalled": STALLED}


def verdict_status(final: str) -> int:
    """The exit status of a final verdict (``satisfied`` … ``stalled``)."""
    return VERDICT_STATUS[final]
