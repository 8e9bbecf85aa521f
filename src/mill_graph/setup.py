from setuptools import find_packages, setup

PACKAGE = 'mill_graph'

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
    description='Running node graphs: the plan and its processes, the ROS environment, the one-process manager node, the DAQ emulator start, the path viewer.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'manager = mill_graph.manager_node:main',
            'path_viewer = mill_graph.path_viewer_node:main',
        ],
    },
)
