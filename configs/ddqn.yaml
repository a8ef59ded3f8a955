# Double DQN: DQN's recipe (configs/dqn.yaml) with the double target.
base: dqn.yaml
algo: ddqn
