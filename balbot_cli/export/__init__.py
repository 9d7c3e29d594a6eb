"""The export layer: the verified controller as code for the robot's firmware.

``c`` renders the sampled controller and the scenarios' reference generators as
freestanding C99 from the Jinja templates in ``templates/``; ``compiled`` builds that C
with the system's compiler and runs it through ctypes (``balbot simulate --controller c``,
and the tests that compare it with the Python controller).
"""

from .c import (
    C_FILES,
    CExport,
    CheckReport,
    CReference,
    check_export,
    check_folder,
    controller_code,
    export_command,
    render_c,
)
from .compiled import CompiledController, NoCompilerError, build_shared_library, find_compiler

__all__ = [
    "C_FILES",
    "CExport",
    "CReference",
    "CheckReport",
    "CompiledController",
    "NoCompilerError",
    "build_shared_library",
    "check_export",
    "check_folder",
    "controller_code",
    "export_command",
    "find_compiler",
    "render_c",
]
