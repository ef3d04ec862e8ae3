from glob import glob

from setuptools import find_packages, setup

package_name = 'fivebar_calibration'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/launch', glob('launch/*.launch.py')),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='fivebar developers',
    maintainer_email='dev@fivebar.invalid',
    description='five-bar home and link-length calibration',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'calibrate = fivebar_calibration.cli.calibrate:main',
            'identify = fivebar_calibration.cli.identify:main',
            'study = fivebar_calibration.cli.study:main',
            'fivebarctl = fivebar_calibration.cli.ctl:main',
        ],
    },
)
