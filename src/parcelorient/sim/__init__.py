"""The simulated conveyor: scene, rendering and exact ground truth for both cameras."""
