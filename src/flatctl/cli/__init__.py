"""The ``flatctl`` command line (the last stage of the pipeline).

Owns the commands (``verify``, ``flatness``, ``gains``, ``plan``, ``simulate``,
``codegen``, ``demo``), their report formatting and JSON documents, the demo that runs
the whole chain, the ``--law`` registry (:data:`LAWS`: which controller ``simulate`` and
``codegen`` build from a model file; new tracker families plug in there), parameter
values (``--param`` and a file's ``[parameters]``), and the rules at the edges: help with
defaults, refused options that do not apply, warnings, output checks before any work,
one-line OS errors, fix hints in CLI spelling, exit 130 on Ctrl-C. Heavy stages are
imported inside the command that needs them, so ``flatctl verify`` does not pay for
CasADi or python-control.

May import: every stage.
"""

from ._codegen import CodegenOutcome, build_controller, codegen_report
from ._demo import DemoReport, course_reference, run_demo
from ._laws import LAWS, LawSpec
from ._main import (
    EXIT_BAD_INPUT,
    EXIT_INTERNAL,
    EXIT_INTERRUPTED,
    EXIT_OK,
    EXIT_REFUTED,
    EXIT_UNKNOWN,
    build_parser,
    main,
)
from ._plan import plan_json, plan_report

__all__ = [
    "EXIT_BAD_INPUT",
    "EXIT_INTERNAL",
    "EXIT_INTERRUPTED",
    "EXIT_OK",
    "EXIT_REFUTED",
    "EXIT_UNKNOWN",
    "LAWS",
    "CodegenOutcome",
    "DemoReport",
    "LawSpec",
    "build_controller",
    "build_parser",
    "codegen_report",
    "course_reference",
    "main",
    "plan_json",
    "plan_report",
    "run_demo",
]
