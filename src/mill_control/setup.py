import glob

from setuptools import find_packages, setup

PACKAGE = 'mill_control'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        ('share/' + PACKAGE + '/config/controllers', glob.glob('config/controllers/*.yaml')),
        ('share/' + PACKAGE + '/config/weights', glob.glob('config/weights/*.yaml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='mill motion maintainers',
    maintainer_email='maintainers@mill-motion.org',
    description='Axis controllers: discrete PID, cross-coupled contour control, H-infinity LTI controllers, mixed-sensitivity synthesis, stability gate.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'hinf_axis = mill_control.axis_node:hinf_main',
            'pid_axis = mill_control.axis_node:pid_main',
            'contour_error = mill_control.contour_node:main',
        ],
    },
)
