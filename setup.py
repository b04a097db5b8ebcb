"""Build hook for the optional compiled LCP kernel (all metadata is in pyproject.toml).

The extension is optional: without a C compiler the package installs and runs
on its pure-numpy implementation of the same algorithm.
"""

from setuptools import Extension, setup

setup(
    ext_modules=[
        Extension(
            "cimpc_drake.lcp._ipm_kernel",
            sources=["cimpc_drake/lcp/_ipm_kernel.c"],
            # loop and function alignment: the small LU loops otherwise run up to 30 % slower
            # depending on where the linker happens to place them
            extra_compile_args=["-O3", "-std=c99", "-falign-functions=64", "-falign-loops=32"],
            optional=True,
        )
    ]
)
