"""Terrain file formats: one module per format, each registering its reader and writer by extension.

| extension | module | holds | library |
| --- | --- | --- | --- |
| ``.ply`` | `ply` | cloud (vertex x, y, z; faces ignored) | plyfile |
| ``.las`` ``.laz`` | `las` | cloud, CRS (GeoKeys or WKT) | laspy + lazrs |
| ``.xyz`` ``.csv`` ``.txt`` | `text` | cloud: 3+ numeric columns, `,` `;` or blank separated, header skipped | numpy |
| ``.pcd`` | `pcd` | cloud (fields x y z; DATA ascii, binary or binary_compressed) | own, PCD v0.7 |
| ``.tif`` ``.tiff`` | `geotiff` | height map (band 1), georeferencing, CRS, nodata → NaN | rasterio |
| ``.npy`` ``.npz`` | `npy` | (n, 3) array = cloud, other 2-D = map; ``.npz``: joulepath's own map or cloud | numpy |
| ``.bag`` ``.mcap`` ``.db3``, ROS 2 bag directory | `rosbag` | cloud: one PointCloud2 topic merged | rosbags |

Importing this package registers them all (in this order, which is the order error messages list them); read and
write files through `joulepath.terrain.io`.
"""

# Registration order is the order error messages list the extensions in.
# isort: off
from joulepath.terrain.formats import ply, las, text, pcd, geotiff, npy  # noqa: F401  (each registers itself)
from joulepath.terrain.formats import rosbag  # noqa: F401
# isort: on
from joulepath.terrain.formats.registry import Format, extensions, lookup, register

__all__ = ["Format", "extensions", "lookup", "register"]
