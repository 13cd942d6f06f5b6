from setuptools import Extension, find_packages, setup

package_name = "agrefine_sim"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml", "LICENSE"]),
    ],
    install_requires=["agrefine", "numpy", "scipy", "PyYAML"],
    # The compiled RK4 of the building model (agrefine_sim/_rk4.c, CPython API only): optional, so that
    # a machine without a C compiler or Python headers still installs; the model then integrates with
    # numpy. -ffp-contract=off: no fused multiply-add, the same roundings as numpy's operations.
    ext_modules=[Extension("agrefine_sim._rk4", ["agrefine_sim/_rk4.c"], optional=True,
                           extra_compile_args=["-O2", "-ffp-contract=off"])],
    zip_safe=False,
    description="Plant models for agrefine (ROS-free)",
    license="Apache-2.0",
    python_requires=">=3.10",
    entry_points={
        "agrefine.commands": ["generate = agrefine_sim.generate:main"],
    },
)
