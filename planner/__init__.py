"""Pure planning: potentials' values and gradients, and (later) fields, lanes and missions."""
