# Central Athens, the 400 m x 400 m of the LiDAR DSM and DEM in ../shared/data/dsm/athens
# (1 m, EPSG:2100 GGRS87 / Greek Grid; UMEP's demo data from the Greek cadastre). The site
# frame's origin is the tile's centre at sea level, so site z is the elevation.
name: Athens (UMEP demo tile)
crs_epsg: 2100
origin: [477000.0, 4206050.0, 0.0]
notes: Origin at the centre of the DSM tile; z = orthometric height as in the DSM.
