"""Setup script of the msbs_bringup ament_python package."""

from glob import glob

from setuptools import find_packages, setup

package_name = 'msbs_bringup'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
        ('share/' + package_name + '/launch', glob('launch/*.launch.py')),
        ('share/' + package_name + '/scenarios', glob('scenarios/*.yaml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='msbs maintainers',
    maintainer_email='msbs-maintainers@msbs-project.org',
    description=(
        'Recorder node, named scenarios, launch file and scenario runner of '
        'the msbs graph.'
    ),
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'recorder_node = msbs_bringup.entry:main',
            'graph = msbs_bringup.entry:graph',
            'run_scenarios = msbs_bringup.run_scenarios:main',
        ],
    },
)
