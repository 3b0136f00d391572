"""Setup script of the msbs_ros_common ament_python package."""

from glob import glob

from setuptools import find_packages, setup

package_name = 'msbs_ros_common'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('msbs_ros_common/config/*.xml')),
    ],
    package_data={package_name: ['config/*.xml']},
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='msbs maintainers',
    maintainer_email='msbs-maintainers@msbs-project.org',
    description=('ROS 2 glue shared by the msbs nodes: ROS environment defaults, graph QoS, '
                 'node main().'),
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
        ],
    },
)
