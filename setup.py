"""ament_python packaging of delayed_arm_sim (colcon build, or pip install).

`ros2 run delayed_arm_sim NAME` runs the executable file
``<prefix>/lib/delayed_arm_sim/NAME``, ``<prefix>`` being the entry of
AMENT_PREFIX_PATH whose ament index lists the package.  The two installs put
the node executables there in two ways, and this file differs between them
in one place, ``WHEEL`` below:

* ``colcon build`` runs ``setup.py install`` (or ``develop``): every console
  script, ``delayed-arm`` and the nodes, goes to ``lib/delayed_arm_sim``
  (setup.cfg), as in every ament_python package.
* ``pip install`` builds a wheel (PEP 517: the ``dist_info`` command, then
  ``bdist_wheel``), whose console scripts always land in ``<venv>/bin``.  So a
  wheel keeps ``delayed-arm`` as its one console script, and installs the
  node launchers of ``launchers/`` (four lines of shell each: the node's
  ``main`` with ``<prefix>/bin/python3``) as data files to
  ``lib/delayed_arm_sim``.  The five generic node names stay off PATH.

An editable install (``pip install -e``) installs no data files, hence no
ament index entry and no launchers: use a regular install (``make install``).
Tested with setuptools 70.1 to 79 (pyproject.toml and the Makefile pin it).
"""

import re
import sys
from glob import glob
from pathlib import Path

from setuptools import find_packages, setup

package_name = 'delayed_arm_sim'

#: The ROS executables, `ros2 run delayed_arm_sim NAME`: NAME -> module:main,
#: read from the launchers (one place names each node's module).
NODES = {
    path.name: re.search(r'from (\S+) import main', path.read_text()).group(1) + ':main'
    for path in sorted(Path('launchers').iterdir())
}
#: The umbrella command, on PATH after `pip install`.
CLI = {'delayed-arm': 'delayed_arm_sim.cli:main'}

#: pip is building a wheel, not colcon installing.
WHEEL = not {'dist_info', 'bdist_wheel'}.isdisjoint(sys.argv[1:])
SCRIPTS = CLI if WHEEL else {**NODES, **CLI}
LAUNCHERS = [(f'lib/{package_name}', [f'launchers/{name}' for name in NODES])] if WHEEL else []

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(include=[package_name, f'{package_name}.*',
                                    'reference_gen', 'adaptive_nn_controller']),
    # the parameter table, read at import (core/params.py)
    package_data={f'{package_name}.core': ['parameters.yaml']},
    data_files=[
        ('share/ament_index/resource_index/packages', [f'resource/{package_name}']),
        (f'share/{package_name}', ['package.xml']),
        (f'share/{package_name}/config', sorted(glob('config/*.yaml'))),
        *LAUNCHERS,
        (f'share/{package_name}/urdf', ['urdf/two_link_arm.urdf']),
        (f'share/{package_name}/foxglove', ['docs/foxglove/layout.json']),
        (f'share/{package_name}/config/sweeps', sorted(glob('config/sweeps/*.yaml'))),
    ],
    python_requires='>=3.10',
    # The ROS 2 Python packages (rclpy, the message packages) are not listed:
    # a ROS install provides them, and naming them here would let pip shadow
    # it.  The standalone route installs them from requirements-ros.txt.
    # dask + distributed run sweeps (`delayed-arm sweep`); neither pulls in ROS,
    # so a Dask worker needs only this package.  numba compiles the cores.
    install_requires=['numpy', 'pyyaml', 'matplotlib', 'mcap', 'tqdm', 'numba',
                      'dask>=2024.1', 'distributed>=2024.1', 'foxglove-sdk>=0.30,<0.31'],
    extras_require={
        'test': ['pytest', 'hypothesis', 'rosbags', 'colcon-common-extensions',
                 'ruff', 'mypy', 'types-PyYAML', 'websockets', 'protobuf'],
    },
    zip_safe=False,
    maintainer='delayed_arm_sim maintainers',
    maintainer_email='delayed-arm-sim@example.com',
    description=('Two-link arm with unknown time-varying delays under adaptive '
                 'neural tracking control, as ROS 2 Jazzy nodes.'),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [f'{name} = {target}' for name, target in SCRIPTS.items()],
        # the control laws controller.law names (core/law_interface.py)
        'delayed_arm_sim.laws': ['adaptive_nn = adaptive_nn_controller.law',
                                 'pd_gravity = adaptive_nn_controller.baselines:PD_GRAVITY',
                                 'computed_torque = adaptive_nn_controller.baselines:COMPUTED_TORQUE'],
    },
)
