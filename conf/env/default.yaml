# The corridor and the robot (SPEC.md section 1), in pixels.
width: 300.0
length: 800.0
robot_radius: 10.0
speed: 10.0
reward_depth: 50.0
goal_reward: 10.0
start_x: 150.0
start_y: 40.0
n_actions: 12
max_steps: 2000
