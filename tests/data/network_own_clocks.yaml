network: {delay: {fixed: 1.0e-4, random: 2.0e-4}, loss: 0.2, seed: 3, agents: {agent2: {offset: 1.0e-5}}}
