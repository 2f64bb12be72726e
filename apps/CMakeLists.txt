# apps/: the applications built on the libraries: the `smodp` tool (apps/smodp) and the offline
# skill annotator it runs (apps/annotate). Nothing under models/, runtime/ or sdk/ depends on
# them.
add_subdirectory(annotate)
add_subdirectory(smodp)
