"""Import open3d, loading the libusb that its wheel links against when the system lacks it.

open3d's Linux wheels link ``libusb-1.0.so.0`` (for RealSense support) and fail to import
on machines without it. The ``libusb-package`` wheel ships that library; preloading it
with ``RTLD_GLOBAL`` satisfies the dynamic linker. Use ``from scenes.o3d import open3d``.
"""

from __future__ import annotations

import ctypes
import importlib
from types import ModuleType


def _import_open3d() -> ModuleType:
    try:
        return importlib.import_module("open3d")
    except ImportError as err:
        if "libusb" not in str(err):
            raise
        import libusb_package

        path = libusb_package.get_library_path()
        if path is None:
            raise ImportError(
                "open3d needs libusb-1.0: install the system package (apt-get install "
                "libusb-1.0-0) or the PyPI package libusb-package"
            ) from err
        ctypes.CDLL(str(path), mode=ctypes.RTLD_GLOBAL)
        return importlib.import_module("open3d")


open3d = _import_open3d()
