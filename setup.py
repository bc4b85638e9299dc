from glob import glob

from setuptools import find_packages, setup

package_name = 'imu_velocity'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
        ('share/' + package_name + '/launch', glob('launch/*.launch.py')),
    ],
    install_requires=['setuptools', 'numpy', 'scipy', 'filterpy', 'rosbags', 'smbus2', 'matplotlib', 'pyyaml', 'numba'],
    zip_safe=True,
    maintainer='imu_velocity maintainers',
    maintainer_email='maintainers@imu-velocity.invalid',
    description='Velocity and odometry from a low-cost MEMS IMU (MPU-6050), with integration baselines.',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'imu-velocity = imu_velocity.cli:main',
            'imu_driver = imu_velocity.nodes.entry:driver',
            'imu_driver_lifecycle = imu_velocity.nodes.entry:driver_lifecycle',
            'velocity_estimator = imu_velocity.nodes.entry:estimator',
            'integration_comparison = imu_velocity.nodes.entry:comparison',
        ],
    },
)
