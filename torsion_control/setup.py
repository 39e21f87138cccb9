"""ament_python package torsion_control.

Every module of the package that defines ``main()`` becomes an executable of
the same name in ``<prefix>/lib/torsion_control/``, where ``ros2 run torsion_control <name>``
looks (see setup.cfg).
"""
from pathlib import Path

from setuptools import setup

PACKAGE = "torsion_control"
HERE = Path(__file__).resolve().parent
EXECUTABLES = sorted(
    p.stem for p in (HERE / PACKAGE).glob("*.py")
    if p.stem != "__init__" and "\ndef main(" in p.read_text()
)

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=[PACKAGE],
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        # the node classes the torsion_ros container can load (component name -> module:class [argument])
        ("share/ament_index/resource_index/torsion_components", [f"resource/torsion_components/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", [str(p.relative_to(HERE)) for p in sorted((HERE / "config").glob("*.yaml"))
                                      + sorted((HERE / "config").glob("*.json"))]),   # + the Foxglove layout
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="torsion bench developers",
    maintainer_email="bench@torsion-bench.org",
    description=(HERE / "package.xml").read_text().split("<description>")[1].split("</description>")[0],
    license="Apache-2.0",
    # each executable through {PACKAGE}._main: stop signals handled before its imports (torsion_ros.stop)
    entry_points={"console_scripts": [f"{m} = {PACKAGE}._main:{m}" for m in EXECUTABLES]},
)
