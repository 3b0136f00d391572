"""Setup script of the msbs_core ament_python package."""

from glob import glob

from setuptools import find_packages, setup

package_name = 'msbs_core'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config',
         glob('msbs_core/config/*.yaml')),
    ],
    package_data={package_name: ['config/*.yaml']},
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='msbs maintainers',
    maintainer_email='msbs-maintainers@msbs-project.org',
    description=(
        'ROS-free core of msbs: parameters, plant physics, sensor model, '
        'control laws, estimator, offline simulation.'
    ),
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
        ],
    },
)
