"""A monotonic clock callable from compiled code, so that the solver's iteration can keep
its deadline itself. It reads CLOCK_MONOTONIC through libc's clock_gettime, the clock
behind ``time.perf_counter`` on Linux, so a deadline computed from ``perf_counter()``
holds inside the kernels. The call is resolved by symbol name, which keeps the kernels
cacheable (about 30 ns a call)."""
import sys
import time

from llvmlite import ir
from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic

CLOCK_MONOTONIC = 1   # <time.h> on Linux


@intrinsic
def _clock_gettime_ns(typingctx):
    sig = types.int64()

    def codegen(context, builder, signature, args):
        i32, i64 = ir.IntType(32), ir.IntType(64)
        timespec = ir.LiteralStructType([i64, i64])
        fnty = ir.FunctionType(i32, [i32, timespec.as_pointer()])
        fn = cgutils.get_or_insert_function(builder.module, fnty, "clock_gettime")
        ts = cgutils.alloca_once(builder, timespec)
        builder.call(fn, [ir.Constant(i32, CLOCK_MONOTONIC), ts])
        zero = ir.Constant(i32, 0)
        sec = builder.load(builder.gep(ts, [zero, zero]))
        nsec = builder.load(builder.gep(ts, [zero, ir.Constant(i32, 1)]))
        return builder.add(builder.mul(sec, ir.Constant(i64, 1_000_000_000)), nsec)
    return sig, codegen


if sys.platform.startswith("linux"):
    @njit(cache=True)
    def monotonic():
        """Seconds of CLOCK_MONOTONIC, on the same scale as ``time.perf_counter()``."""
        return _clock_gettime_ns() * 1e-9
else:  # pragma: no cover - the project targets Linux (ROS 2 Jazzy on Debian)
    @njit(cache=True)
    def monotonic():
        """No compiled clock here: deadlines are kept between attempts only."""
        return -1.0


def now() -> float:
    """The clock the kernels compare deadlines with."""
    return time.perf_counter()
