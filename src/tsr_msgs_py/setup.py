from glob import glob

from setuptools import find_packages, setup

PACKAGE = "tsr_msgs_py"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    py_modules=["tsr_node_start"],  # stdlib-only entry of the node executables
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        ("share/" + PACKAGE, ["package.xml"]),
        ("share/" + PACKAGE + "/config", glob("config/*.yaml")),
        ("lib/" + PACKAGE, ["scripts/recorder_node", "scripts/foxglove_bridge", "scripts/tsr_bag",
                                  "scripts/tsr_report"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="tsr-sil developers",
    maintainer_email="dev@tsr-sil.example.org",
    description="TSR wire and log format: typed views over standard messages, topics, QoS, validation, MCAP bags",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "recorder_node = tsr_node_start:recorder_node",
            "foxglove_bridge = tsr_node_start:foxglove_bridge",
            "tsr-bag = tsr_msgs_py.bag_cli:main",
            "tsr-report = tsr_msgs_py.report:main"
        ],
    },
)
