"""The wheel ships softcli's default files: configs/, experiments/ and data/ of the repository are
copied into the package as softcli/_data/ when a wheel is built, so an installed softcli finds its
default robot, rigs, experiments and the thesis's data without the repository (softcli.defaults).
An editable install reads the repository's own files instead. Everything else is in pyproject.toml.
"""
import shutil
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

SHIPPED = ("configs", "experiments", "data")  # folders of the repository that the package needs
SUFFIXES = (".yaml", ".yml", ".json", ".csv")


class BuildWithDefaults(build_py):
    def run(self):
        super().run()
        if getattr(self, "editable_mode", False):
            return
        here = Path(__file__).resolve().parent
        dest = Path(self.build_lib) / "softcli" / "_data"
        shutil.rmtree(dest, ignore_errors=True)  # a file deleted from the repository leaves no stale copy
        for name in SHIPPED:
            for f in sorted((here / name).rglob("*")):
                if f.is_file() and f.suffix in SUFFIXES:
                    target = dest / f.relative_to(here)
                    target.parent.mkdir(parents=True, exist_ok=True)
                    shutil.copy2(f, target)


setup(cmdclass={"build_py": BuildWithDefaults})
