"""Setup script of the msbs_analysis ament_python package."""

from glob import glob

from setuptools import find_packages, setup

package_name = 'msbs_analysis'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='msbs maintainers',
    maintainer_email='msbs-maintainers@msbs-project.org',
    description=(
        'Offline analysis of recorded msbs bags: metrics per strategy segment, '
        'balance estimate, report with plots.'
    ),
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'msbs_analyse = msbs_analysis.cli:main',
        ],
    },
)
