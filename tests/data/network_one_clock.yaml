network: {delay: 2.0e-4, loss: 0.1, seed: 1}
