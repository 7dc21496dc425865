"""Built-in plugin lammps (in progress)."""
