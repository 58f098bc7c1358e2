"""Object code of a lane program's LLVM IR (:mod:`quadtrack.lanes.llvmgen`).

Imported by :mod:`~quadtrack.lanes.llvmgen` to compile in its own process, and run as a script
(``python _objcode.py CPU FEATURES PATH TMP`` with the IR on stdin; it imports llvmlite
alone) so that several programs compile at once, one process each: llvmlite serialises the
calls of one process. Both ways run the same target machine and passes, so the object code is
the same byte for byte.
"""

from __future__ import annotations

import os
import sys

import llvmlite.binding as ll


def target_machine(cpu: str, features: str):
    """LLVM's target machine for the host triple, ``cpu`` and ``features`` (at -O3, for code
    loaded by MCJIT)."""
    ll.initialize_native_target()
    ll.initialize_native_asmprinter()
    return ll.Target.from_default_triple().create_target_machine(
        cpu=cpu, features=features, opt=3, codemodel="jitdefault")


def compile_object(ir: str, tm) -> bytes:
    """``ir`` verified, optimised by LLVM's O3 pipeline and emitted as object code."""
    mod = ll.parse_assembly(ir)
    mod.verify()
    pb = ll.create_pass_builder(tm, ll.create_pipeline_tuning_options(speed_level=3))
    pb.getModulePassManager().run(mod, pb)
    return tm.emit_object(mod)


def main(argv: list[str]) -> None:
    cpu, features, path, tmp = argv
    obj = compile_object(sys.stdin.read(), target_machine(cpu, features))
    with open(tmp, "wb") as f:
        f.write(obj)
    os.replace(tmp, path)


if __name__ == "__main__":
    main(sys.argv[1:])
