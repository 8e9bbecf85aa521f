from setuptools import find_packages, setup

PACKAGE = 'mill_ros'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='mill motion maintainers',
    maintainer_email='maintainers@mill-motion.org',
    description='The thin ROS 2 layer between the ROS-free cores and the nodes: QoS, message conversion, declared parameters, spinning.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
        ],
    },
)
