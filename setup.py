"""Build hook: the C observer core is compiled here (see fto_fmi/core.py)."""
from setuptools import setup

setup()
