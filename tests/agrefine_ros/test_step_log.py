"""agrefine_ros.step_log: INFO up to the first pass round the plan, then one step a period."""
from agrefine_ros.step_log import StepLog


class _Log:
    def info(self, line):
        return "info"

    def debug(self, line):
        return "debug"


def test_every_step_of_the_first_pass_then_one_step_a_period(monkeypatch):
    clock = [100.0]
    monkeypatch.setattr("agrefine_ros.step_log.time.monotonic", lambda: clock[0])
    logs = StepLog(_Log(), positions=3, period=10.0)
    levels = []
    for k in range(3):  # the plan's positions: every line at INFO
        levels.append((logs(k)(""), logs.new_period))
    assert levels == [("info", False)] * 3
    assert (logs(3)(""), logs.new_period) == ("info", True)   # the first step past them starts a period
    assert (logs(3)(""), logs.new_period) == ("info", False)  # that step's other lines: INFO too
    clock[0] += 9.9
    assert logs(4)("") == "debug" and not logs.new_period
    clock[0] += 0.2
    assert (logs(5)(""), logs.new_period) == ("info", True)
