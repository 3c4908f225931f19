from glob import glob

from setuptools import find_packages, setup

PACKAGE = "tsr_sil"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        ("share/" + PACKAGE, ["package.xml"]),
        ("share/" + PACKAGE + "/config", glob("config/*.yaml")),
        ("lib/" + PACKAGE, ["scripts/tsr_sil", "scripts/tsr_reproduce", "scripts/tsr_campaign",
                                   "scripts/tsr_approach_figures"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="tsr-sil developers",
    maintainer_email="dev@tsr-sil.example.org",
    description="What runs the TSR nodes: the tsr-sil runner, the ROS-free core loop, campaigns, reproduction",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "tsr-sil = tsr_sil.sil:main",
            "tsr-reproduce = tsr_sil.reproduce:main",
            "tsr-campaign = tsr_sil.campaign:main",
            "tsr-approach-figures = tsr_sil.approach_figures:main",
        ],
    },
)
