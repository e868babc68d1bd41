# The cffi extensions are declared here because setuptools has no pyproject key for cffi_modules.
from setuptools import setup

setup(cffi_modules=["python/hgdo/_build_cffi.py:ffibuilder",
                    "python/hgdo/_build_cffi.py:fw_ffibuilder"])
