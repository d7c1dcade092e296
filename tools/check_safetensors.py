"""Lists the tensors of a safetensors file with the reference `safetensors`
package (numpy backend, as a PyTorch user would load it), one line each:
`name dtype shape`, then the metadata keys. Used by dasr-nn's tests."""
import sys

from safetensors import safe_open

with safe_open(sys.argv[1], framework="numpy") as f:
    for name in sorted(f.keys()):
        t = f.get_tensor(name)
        print(name, t.dtype, "x".join(str(d) for d in t.shape))
    print("metadata", " ".join(sorted((f.metadata() or {}).keys())))
