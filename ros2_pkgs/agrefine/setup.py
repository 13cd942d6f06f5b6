from setuptools import Extension, find_packages, setup

package_name = "agrefine"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml", "LICENSE"]),
    ],
    install_requires=["numpy", "scipy", "PyYAML", "matplotlib", "cryptography"],
    # The input search's bookkeeping compiled (agrefine/search/_pairs.c, CPython API only): optional, so that a
    # machine without a C compiler or Python headers still installs; agrefine.search.pairs then uses numpy.
    # -ffp-contract=off as for agrefine_sim._rk4 (the kernel only compares, copies and negates).
    ext_modules=[Extension(package_name + ".search._pairs", [package_name + "/search/_pairs.c"], optional=True,
                           extra_compile_args=["-O2", "-ffp-contract=off"])],
    zip_safe=False,
    description="Compositional abstraction refinement for control synthesis",
    license="Apache-2.0",
    python_requires=">=3.10",
    entry_points={"console_scripts": ["agrefine = agrefine.cli:main"]},
)
