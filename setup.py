"""ament_python packaging of delayed_arm_sim (colcon build, or pip install).

`ros2 run delayed_arm_sim NAME` looks for an executable file
``<prefix>/lib/delayed_arm_sim/NAME``, where ``<prefix>`` is the entry of
AMENT_PREFIX_PATH whose ament index lists the package.  The two ways of
installing the package put one there differently:

* ``colcon build`` runs ``setup.py install``, and setup.cfg sends setuptools'
  console scripts to ``$base/lib/delayed_arm_sim``: those are the executables,
  as in every ament_python package.
* ``pip install`` builds a wheel, and a wheel's console scripts always land in
  ``<venv>/bin``.  So a wheel build (and only a wheel build: the ``dist_info``
  and ``bdist_wheel`` commands below, which colcon never runs) keeps
  ``delayed-arm`` as its one console script, and adds, as data files under
  ``lib/delayed_arm_sim``, one small launcher per node that runs the node's
  ``main`` with the interpreter of the prefix it is installed in
  (``<prefix>/bin/python3``).  The five generic node names stay off PATH.

An editable install (``pip install -e``) installs no data files, hence no
ament index entry and no launchers: use a regular install (``make install``).
"""

import os
import stat
from glob import glob

from setuptools import setup
from setuptools.command.dist_info import dist_info as _dist_info

try:  # setuptools >= 70.1 ships bdist_wheel; before that the `wheel` package did
    from setuptools.command.bdist_wheel import bdist_wheel as _bdist_wheel
except ImportError:  # pragma: no cover - depends on the build environment
    try:
        from wheel.bdist_wheel import bdist_wheel as _bdist_wheel
    except ImportError:  # no wheel can be built here (e.g. colcon's setuptools)
        _bdist_wheel = None

package_name = 'delayed_arm_sim'

#: The ROS executables: `ros2 run delayed_arm_sim NAME`.
NODES = {
    'plant': 'delayed_arm_sim.nodes.plant_node:main',
    'recorder': 'delayed_arm_sim.nodes.recorder_node:main',
    'player': 'delayed_arm_sim.nodes.player_node:main',
    'reference': 'reference_gen.reference_node:main',
    'controller': 'adaptive_nn_controller.controller_node:main',
}
#: The umbrella command, on PATH after `pip install`.
CLI = {'delayed-arm': 'delayed_arm_sim.cli:main'}

LAUNCHER_DIR = os.path.join('build', 'ament_launchers')

LAUNCHER = """\
#!/bin/sh
# `ros2 run {package} {name}` in a pip-installed environment: runs {target}
# with the Python of the prefix this file is installed in (<prefix>/bin).
# Written by delayed_arm_sim's setup.py for wheel builds only; a colcon build
# installs setuptools' own console script here instead.
python="$(dirname -- "$0")/../../bin/python3"
[ -x "$python" ] || python=python3
exec "$python" -c 'import sys
if sys.path and sys.path[0] == "":
    del sys.path[0]  # import the installed package, not one in the caller cwd
sys.argv = sys.argv[1:]
from {module} import {function}
sys.exit({function}())' "$0" "$@"
"""


def write_launchers(directory=LAUNCHER_DIR):
    """One executable launcher per node; returns their paths."""
    os.makedirs(directory, exist_ok=True)
    paths = []
    for name, target in sorted(NODES.items()):
        module, function = target.split(':')
        path = os.path.join(directory, name)
        with open(path, 'w') as handle:
            handle.write(LAUNCHER.format(package=package_name, name=name,
                                         target=target, module=module,
                                         function=function))
        mode = os.stat(path).st_mode
        os.chmod(path, mode | stat.S_IXUSR | stat.S_IXGRP | stat.S_IXOTH)
        paths.append(path)
    return paths


def wheel_layout(dist):
    """What a wheel installs instead: only `delayed-arm` in bin, and the
    node launchers in lib/delayed_arm_sim."""
    dist.entry_points = {'console_scripts': [
        f'{name} = {target}' for name, target in CLI.items()]}
    launchers = (f'lib/{package_name}', write_launchers())
    dist.data_files = [entry for entry in (dist.data_files or [])
                       if entry[0] != launchers[0]] + [launchers]


class dist_info(_dist_info):
    """The metadata pip prepares for a wheel (the wheel reuses it)."""

    def run(self):
        wheel_layout(self.distribution)
        super().run()


cmdclass = {'dist_info': dist_info}
if _bdist_wheel is not None:
    class bdist_wheel(_bdist_wheel):
        """A wheel, also when built without prepared metadata."""

        def run(self):
            wheel_layout(self.distribution)
            super().run()

    cmdclass['bdist_wheel'] = bdist_wheel


setup(
    name=package_name,
    version='0.1.0',
    packages=[
        package_name,
        f'{package_name}.core',
        f'{package_name}.ros',
        f'{package_name}.nodes',
        f'{package_name}.bag',
        f'{package_name}.experiment',
        'reference_gen',
        'adaptive_nn_controller',
    ],
    data_files=[
        ('share/ament_index/resource_index/packages', [f'resource/{package_name}']),
        (f'share/{package_name}', ['package.xml']),
        (f'share/{package_name}/config', sorted(glob('config/*.yaml'))),
    ],
    python_requires='>=3.10',
    # The ROS 2 Python packages (rclpy, the message packages) are not listed:
    # a ROS install provides them, and naming them here would let pip shadow
    # it.  The standalone route installs them from requirements-ros.txt.
    install_requires=['numpy', 'numba', 'pyyaml', 'matplotlib', 'mcap', 'tqdm'],
    extras_require={
        'test': ['pytest', 'hypothesis', 'rosbags', 'colcon-common-extensions'],
    },
    zip_safe=False,
    maintainer='delayed_arm_sim maintainers',
    maintainer_email='delayed-arm-sim@example.com',
    description=('Two-link arm with unknown time-varying delays under adaptive '
                 'neural tracking control, as ROS 2 Jazzy nodes.'),
    license='Apache-2.0',
    cmdclass=cmdclass,
    entry_points={
        'console_scripts': [
            f'{name} = {target}' for name, target in {**NODES, **CLI}.items()],
    },
)
