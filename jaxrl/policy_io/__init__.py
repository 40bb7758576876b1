"""What is done with a trained result: save and load it whole (`saving`), ship its
policy as one file (`export`), draw its episodes (`video`).

Nothing here is imported by `import jaxrl`: each module loads on first use.
"""
