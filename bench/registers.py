"""Registers and stack frame per CUDA kernel of warpdem's kernel modules, without a GPU.

Warp compiles the modules ahead of time for an architecture with NVRTC (it needs no driver),
and this reads each kernel's register count (EIATTR_REGCOUNT) and stack frame in bytes
(EIATTR_FRAME_SIZE: spills and local arrays) from the cubin's .nv.info section: the numbers
ptxas -v or Nsight Compute's "Registers Per Thread" give. Occupancy follows: 65,536 registers
per multiprocessor, allocated per thread in multiples of 8, 256 threads a block.

    python bench/registers.py                 # sm_90 (H100, H200): particle_contacts, mesh_contacts, integrate
    python bench/registers.py --arch 80 --module coarse
"""

from __future__ import annotations

import argparse
import glob
import importlib
import os
import struct
import sys
import tempfile

import warp as wp

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

EIATTR_FRAME_SIZE, EIATTR_REGCOUNT = 0x11, 0x2F
EIFMT_SVAL = 4  # an attribute with a payload of (symbol index, value)


def cubin_attributes(path: str) -> dict[str, dict[str, int]]:
    """{kernel symbol: {"registers": n, "frame_bytes": n}} from an ELF64 cubin."""
    data = open(path, "rb").read()
    shoff = struct.unpack_from("<Q", data, 0x28)[0]
    shentsize, shnum, shstrndx = struct.unpack_from("<HHH", data, 0x3A)
    secs = [struct.unpack_from("<IIQQQQIIQQ", data, shoff + k * shentsize) for k in range(shnum)]

    def cstr(base, off):
        end = data.index(b"\0", base + off)
        return data[base + off : end].decode()

    names = [cstr(secs[shstrndx][4], s[0]) for s in secs]
    symtab = next(s for s, n in zip(secs, names) if n == ".symtab")
    strtab = secs[symtab[6]][4]
    syms = [cstr(strtab, struct.unpack_from("<IBBHQQ", data, symtab[4] + 24 * k)[0]) for k in range(symtab[5] // 24)]
    out: dict[str, dict[str, int]] = {}
    for s, n in zip(secs, names):
        if n != ".nv.info":
            continue
        p, end = s[4], s[4] + s[5]
        while p < end:
            fmt, attr, size = struct.unpack_from("<BBH", data, p)
            if fmt != EIFMT_SVAL:
                p += 4  # the other formats carry their value in the 2 bytes of `size`
                continue
            if size == 8 and attr in (EIATTR_FRAME_SIZE, EIATTR_REGCOUNT):
                sym, val = struct.unpack_from("<II", data, p + 4)
                out.setdefault(syms[sym], {})["registers" if attr == EIATTR_REGCOUNT else "frame_bytes"] = val
            p += 4 + size
    return out


def blocks_per_sm(registers: int, block: int = 256) -> int:
    """Resident blocks per multiprocessor allowed by registers (65,536, 8-register granules)."""
    per_thread = -(-registers // 8) * 8
    return min(65536 // (per_thread * block), 2048 // block)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--arch", type=int, default=90)
    ap.add_argument(
        "--module",
        nargs="+",
        default=["particle_contacts", "mesh_contacts", "integrate"],
        help="modules of warpdem.kernels (the step's hot kernels by default)",
    )
    args = ap.parse_args()
    wp.config.log_level = wp.LOG_WARNING
    wp.init()
    for module in args.module:
        mod = importlib.import_module(f"warpdem.kernels.{module}")
        out = tempfile.mkdtemp(prefix="warpdem-aot-")
        wp.compile_aot_module(mod, arch=args.arch, module_dir=out, use_ptx=False)
        cubin = glob.glob(os.path.join(out, "*.cubin"))[0]
        print(f"{os.path.basename(cubin)} (warp {wp.__version__}, sm_{args.arch})")
        print(f"{'kernel':<44} {'registers':>9} {'frame B':>7} {'blocks/SM (256)':>15}")
        for name, a in sorted(cubin_attributes(cubin).items()):
            if name.endswith("_cuda_kernel_forward"):
                r = a.get("registers", 0)
                print(f"{name[: -len('_cuda_kernel_forward')]:<44} {r:>9} {a.get('frame_bytes', 0):>7} {blocks_per_sm(r):>15}")


if __name__ == "__main__":
    main()
