"""Install rotor_model and rotor_monitor (colcon ament_python or pip)."""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'rotor_monitor'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*', 'bench']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        ('share/' + PACKAGE + '/config', glob('config/*.yaml') + glob('config/*.dbc')),
        ('share/' + PACKAGE + '/launch', glob('launch/*.py')),
    ],
    package_data={'rotor_model': ['data/*'], 'rotor_monitor': [
        'data/*', 'campaign/migrations/alembic.ini', 'campaign/migrations/script.py.mako',
        'campaign/migrations/versions/*.py']},
    include_package_data=True,
    python_requires='>=3.11',
    # Lower bounds: what the code needs; upper bounds: the APIs relied on. The exact versions
    # tested are pinned in constraints.txt (`make lock` regenerates it).
    install_requires=[
        'numpy>=1.26,<3',
        'scipy>=1.11,<2',
        'pyyaml>=6,<7',
        'ruamel.yaml>=0.18,<0.20',
        'pydantic>=2.5,<3',
        'pint>=0.23,<0.26',
        'matplotlib>=3.8,<4',
        'pillow>=10,<14',
        'python-can>=4.3,<5',
        'cantools>=39,<46',
        'rosbags>=0.10,<0.12',
        'mcap>=1.1,<2',
        'rerun-sdk>=0.41,<0.42',
        'pyuff>=2.4,<3',
        'tqdm>=4.66,<5',
        'rich>=13,<16',
        'threadpoolctl>=3,<4',
        'sqlalchemy>=2.0,<2.2',
        'alembic>=1.13,<2',
    ],
    extras_require={
        'ros': [
            'ros-kilted-rclpy',
            'ros-kilted-common-interfaces',
            'ros-kilted-diagnostic-msgs',
            'ros-kilted-rmw-fastrtps-cpp',
        ],
        # Build the rotor_monitor_msgs interface package into the venv (`make msgs`): the
        # wheels' metadata does not pull in ament_package, the include-directories and
        # ros-core CMake modules nor the core generators, so they are listed.
        'msgs': [
            'ros-kilted-ament-cmake',
            'ros-kilted-ament-cmake-ros',
            'ros-kilted-ament-cmake-ros-core',
            'ros-kilted-ament-cmake-include-directories',
            'ros-kilted-ament-package',
            'ros-kilted-rosidl-default-generators',
            'ros-kilted-rosidl-core-generators',
            'catkin_pkg',
            'cmake>=3.20',
            'ninja',
        ],
        # PostgreSQL catalogs and campaign replay on a Dask cluster.
        'campaign': [
            'psycopg[binary]>=3.1,<4',
            'distributed>=2024.1',
            'dask>=2024.1',
        ],
        'test': [
            'pytest>=7',
            'pytest-timeout>=2.2',
            'pytest-xdist>=3.5,<4',
            'hypothesis>=6.100',
            'mcap-ros2-support>=0.5',
            'mypy>=1.10',
            'ruff>=0.5',
            'ros-kilted-ament-flake8',
            'ros-kilted-ament-pep257',
            'flake8>=7',
            'flake8-builtins',
            'flake8-comprehensions',
            'flake8-docstrings',
            'flake8-import-order',
            'flake8-quotes',
            'pydocstyle',
        ],
        'docs': [
            'mkdocs>=1.6,<2',
            'mkdocs-material>=9.5,<10',
            'mkdocstrings[python]>=0.26',
        ],
        'bench': [
            'ross-rotordynamics==2.3.0',
            'plotly<6',
        ],
    },
    zip_safe=True,
    maintainer='rotor_monitor developers',
    maintainer_email='rotor-monitor@example.org',
    description='Driveline rotordynamics predictions and live ROS 2 monitoring for test rigs.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'rotor-model = rotor_model.cli:main',
            'rotor-monitor = rotor_monitor.cli:main',
            'model_node = rotor_monitor.ros.model_node:main',
            'comparator_node = rotor_monitor.ros.comparator_node:main',
            'ingest_node = rotor_monitor.ros.ingest_node:main',
        ],
    },
)
