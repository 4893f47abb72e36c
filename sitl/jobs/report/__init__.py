"""Flight report of a SITL run: metrics (``summary.json``), plots in the style of the paper's Figs. 7-9, and
one page ``report.md`` (and ``report.html``) setting each metric against what the paper reports.

Inputs: the ground-truth log of the run (``mba sitl --log FILE``, format in :mod:`sitl.executive.truthlog`), the
ground-station commands flown (``[[command]]`` tables of the scenario file, read by :func:`load_commands`)
and the airframe.

Rooms: :mod:`.commands` (the ``[[command]]`` tables), :mod:`.metrics` (``summary.json``), :mod:`.plots`,
:mod:`.page` (``report.md``, ``report.html``, ``python -m sitl.jobs.report RUN_DIR``).
"""

from sitl.jobs.report.commands import Command, CommandError, command_targets, load_commands, parse_commands
from sitl.jobs.report.metrics import load_truth, metrics, step_response
from sitl.jobs.report.page import main, paper_reference_for, scenario_id, write_report

__all__ = ["Command", "CommandError", "command_targets", "load_commands", "parse_commands", "load_truth", "metrics",
           "step_response", "main", "paper_reference_for", "scenario_id", "write_report"]
