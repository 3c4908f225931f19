from glob import glob

from setuptools import find_packages, setup

PACKAGE = "tsr_controller"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        ("share/" + PACKAGE, ["package.xml"]),
        ("share/" + PACKAGE + "/config", glob("config/*.yaml")),
        ("lib/" + PACKAGE, ["scripts/controller_node"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="tsr-sil developers",
    maintainer_email="dev@tsr-sil.example.org",
    description="TSR tracking law and the controller node",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "controller_node = tsr_node_start:controller_node",
        ],
    },
)
