"""The process around a learner's program: compiled executables kept in process
(`compiled`), JAX's persistent compile cache (`cache`), device choice (`devices`),
orbax checkpoints (`checkpoint`), the runner behind `jaxrl.train` (`runner`), its
progress line (`progress`) and training on from a result (`continuation`).

Nothing here is imported by `import jaxrl`: each module loads on first use.
"""
