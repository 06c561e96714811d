"""The shipped default object database (binary PLY meshes + database.json), see perception.shapes."""
